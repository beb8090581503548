;;; operator.clp - the operator's overrides (thesis 3.2: "deactivating the AI software agent
;;; or reconfiguring the mission"). Each rule consumes (retracts) its operator-command fact;
;;; a command no rule consumes is counted and logged by the supervisor.
;;; State: (agent (enabled)), (operator-loiter (active) (seq) (since)).
;;;
;;; Loiter here: the aircraft circles where it was when the command was taken, at its
;;; altitude then (the supervisor captures the centre once per command, by its seq; radius
;;; and direction are the failsafe loiter's), until resume. Agent off and return home win,
;;; as over every claim below them, and end it (a later agent on or resume does not bring
;;; back an old centre). A leader that loiters is still the leader: its followers keep
;;; formation on it. A follower that loiters leaves its slot.

(deffacts operator-state
  (agent (enabled TRUE))
  (operator-loiter (active FALSE)))

(defrule operator-agent-off
  (declare (salience 100))
  ?cmd <- (operator-command (command agent-off))
  ?a <- (agent)
  ?lo <- (operator-loiter)
  =>
  (retract ?cmd)
  (modify ?a (enabled FALSE))
  (modify ?lo (active FALSE)))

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
  ?lo <- (operator-loiter)
  =>
  (retract ?cmd)
  (modify ?rh (active TRUE) (since ?now) (cause "operator command"))
  (modify ?lo (active FALSE)))

(defrule operator-resume
  "Clear a latched return home, the stale-leader chain and an operator loiter."
  (declare (salience 100))
  ?cmd <- (operator-command (command resume))
  ?rh <- (return-home)
  ?fs <- (leader-failsafe)
  ?lo <- (operator-loiter)
  =>
  (retract ?cmd)
  (modify ?rh (active FALSE) (cause ""))
  (modify ?fs (stage none) (since 0.0))
  (modify ?lo (active FALSE)))

(defrule operator-loiter-here
  "Loiter here: in force from this tick (its seq tells the supervisor a new centre is due)."
  (declare (salience 100))
  (clock (now ?now))
  ?cmd <- (operator-command (seq ?seq) (command loiter-here))
  ?lo <- (operator-loiter)
  =>
  (retract ?cmd)
  (modify ?lo (active TRUE) (seq ?seq) (since ?now)))

(defrule operator-loiter
  "Circle the captured centre (priority 660: above the stale-leader chain and an election,
   below return home, emergency space, stale own telemetry and agent off)."
  (logical
    (operator-loiter (active TRUE))
    (own (role ?role) (in-formation ?in)))
  =>
  (assert (claim (priority 660) (source operator-loiter)
                 (module navigation) (mode navigation) (in-control TRUE) (action loiter_here)
                 (reason (str-cat "operator: loiter here"
                                  (if (and (eq ?role follower) (eq ?in TRUE))
                                   then " (follower: left its formation slot)"
                                   else (if (eq ?role leader)
                                         then " (leader: the followers keep formation on it)"
                                         else "")))))))

(defrule personal-space-while-loitering
  "Loitering on the operator's command with a peer in personal space: collision avoidance
   first, then the loiter resumes round the same centre (as on the way home; not for a
   leader, which leaves personal space to its followers)."
  (logical
    (operator-loiter (active TRUE))
    (own (role ~leader))
    (exists (peer (zone personal)))
    (proposal (module collision_avoidance) (opinion TRUE)))
  =>
  (assert (claim (priority 670) (source personal-space-while-loitering)
                 (module collision_avoidance) (mode collision_avoidance) (in-control TRUE)
                 (w-collision-avoidance 1.0)
                 (reason "peer in personal space while loitering: collision avoidance"))))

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
