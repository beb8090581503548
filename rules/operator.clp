;;; operator.clp - the operator's overrides (thesis 3.2: "deactivating the AI software agent
;;; or reconfiguring the mission"). Each rule consumes (retracts) its operator-command fact;
;;; a command no rule consumes is counted and logged by the supervisor.
;;; State: (agent (enabled)).

(deffacts operator-state
  (agent (enabled TRUE)))

(defrule operator-agent-off
  (declare (salience 100))
  ?cmd <- (operator-command (command agent-off))
  ?a <- (agent)
  =>
  (retract ?cmd)
  (modify ?a (enabled FALSE)))

(defrule operator-agent-on
  (declare (salience 100))
  ?cmd <- (operator-command (command agent-on))
  ?a <- (agent)
  =>
  (retract ?cmd)
  (modify ?a (enabled TRUE)))

(defrule agent-off
  "Agent switched off: command nothing, say so (the heartbeat shows AGENT_OFF)."
  (logical (agent (enabled FALSE)))
  =>
  (assert (claim (priority 1000) (source agent-off)
                 (module none) (mode unattended) (in-control FALSE) (action release)
                 (reason "agent deactivated by the operator"))))

(defrule operator-return-home
  (declare (salience 100))
  (clock (now ?now))
  ?cmd <- (operator-command (command return-home))
  ?rh <- (return-home)
  =>
  (retract ?cmd)
  (modify ?rh (active TRUE) (since ?now) (cause "operator command")))

(defrule operator-resume
  "Clear a latched return home and the stale-leader chain."
  (declare (salience 100))
  ?cmd <- (operator-command (command resume))
  ?rh <- (return-home)
  ?fs <- (leader-failsafe)
  =>
  (retract ?cmd)
  (modify ?rh (active FALSE) (cause ""))
  (modify ?fs (stage none) (since 0.0)))

(defrule operator-change-formation
  (declare (salience 100))
  ?cmd <- (operator-command (command change-formation)
                            (argument ?n&:(integerp ?n)&:(>= ?n 0)))
  =>
  (retract ?cmd)
  (assert (request (kind change-formation) (value ?n))))

(defrule operator-change-leader
  (declare (salience 100))
  ?cmd <- (operator-command (command change-leader) (argument ?id&:(integerp ?id)&:(>= ?id 0)))
  ?l <- (leadership)
  =>
  (retract ?cmd)
  (modify ?l (elected ?id))
  (assert (request (kind change-leader) (value ?id))))
