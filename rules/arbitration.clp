;;; arbitration.clp - which module's output reaches the autopilot (thesis Figure 4.6).
;;;
;;; Every rule here asserts a claim under (logical ...): the claim lives exactly as long as
;;; its conditions hold. select-decision copies the highest-priority claim into the
;;; decision fact the supervisor reads. Claim priorities (see rules/README.md):
;;;   1000 operator agent off      900 own telemetry stale     800 emergency space
;;;    750 personal space homeward  700 return home      650 elected leader (self)
;;;    600 stale-leader chain
;;;    500 personal space blend     350 configuration mismatch   300 formation
;;;    200 navigation
;;;      0 nothing to do (release)

(defrule emergency-collision-avoidance
  "Emergency space: collision avoidance alone."
  (logical
    (exists (peer (zone emergency)))
    (proposal (module collision_avoidance) (opinion TRUE)))
  =>
  (assert (claim (priority 800) (source emergency-collision-avoidance)
                 (module collision_avoidance) (mode collision_avoidance) (in-control TRUE)
                 (w-collision-avoidance 1.0)
                 (reason "peer in emergency space: collision avoidance alone"))))

(defrule emergency-without-avoidance
  "Emergency space but collision avoidance is silent: do not keep steering into the peer."
  (logical
    (exists (peer (zone emergency)))
    (proposal (module collision_avoidance) (opinion FALSE)))
  =>
  (assert (claim (priority 790) (source emergency-without-avoidance)
                 (module none) (mode failsafe) (in-control FALSE) (action release)
                 (reason "peer in emergency space and collision avoidance has no proposal: autopilot in control"))))

(defrule personal-blend-formation
  "Personal space, follower in formation: collision avoidance and formation, equal weights."
  (logical
    (exists (peer (zone personal)))
    (own (role follower) (in-formation TRUE))
    (proposal (module collision_avoidance) (opinion TRUE))
    (proposal (module formation) (opinion TRUE)))
  =>
  (assert (claim (priority 500) (source personal-blend-formation)
                 (module blend) (mode collision_avoidance) (in-control TRUE)
                 (w-collision-avoidance 0.5) (w-formation 0.5)
                 (reason "peer in personal space: collision avoidance blended with formation"))))

(defrule personal-blend-navigation
  "Personal space, leader or no formation: collision avoidance and navigation, equal weights."
  (logical
    (exists (peer (zone personal)))
    (own (role ?role) (in-formation ?in))
    (test (or (neq ?role follower) (eq ?in FALSE)))
    (proposal (module collision_avoidance) (opinion TRUE))
    (proposal (module navigation) (opinion TRUE)))
  =>
  (assert (claim (priority 500) (source personal-blend-navigation)
                 (module blend) (mode collision_avoidance) (in-control TRUE)
                 (w-collision-avoidance 0.5) (w-navigation 0.5)
                 (reason "peer in personal space: collision avoidance blended with navigation"))))

(defrule personal-collision-avoidance
  "Personal space and only collision avoidance has an opinion."
  (logical
    (exists (peer (zone personal)))
    (proposal (module collision_avoidance) (opinion TRUE)))
  =>
  (assert (claim (priority 480) (source personal-collision-avoidance)
                 (module collision_avoidance) (mode collision_avoidance) (in-control TRUE)
                 (w-collision-avoidance 1.0)
                 (reason "peer in personal space: collision avoidance"))))

(defrule config-mismatch-no-join
  "A follower whose leader flies another formation or mission does not join: it loiters
   where it is, out of the slots the others fly, and says so; avoidance still outranks it,
   and the operator can bring it home or switch the agent off."
  (logical
    (own (role follower))
    (leader (id ?l&~31))
    (heard (id ?l) (config different)))
  =>
  (assert (claim (priority 350) (source config-mismatch-no-join)
                 (module failsafe) (mode failsafe) (in-control TRUE) (action loiter)
                 (reason (str-cat "leader " ?l " flies another formation or mission: "
                                  "not joining, loitering")))))

(defrule config-mismatch-virtual-no-join
  "In a virtual-leader formation (leader id 31) every aircraft computes the leader from its
   own mission: with a peer on another configuration nobody can tell whose is right, so this
   aircraft does not join either."
  (logical
    (own (role follower))
    (leader (id 31))
    (exists (heard (config different))))
  =>
  (assert (claim (priority 350) (source config-mismatch-virtual-no-join)
                 (module failsafe) (mode failsafe) (in-control TRUE) (action loiter)
                 (reason "a peer flies another formation or mission: not joining the virtual-leader formation, loitering"))))

(defrule follower-formation
  "Follower in synchronization or maintain mode: the formation module flies."
  (logical
    (own (role follower) (in-formation TRUE))
    (proposal (module formation) (opinion TRUE) (mode ?m&synchronization|maintain)))
  =>
  (assert (claim (priority 300) (source follower-formation)
                 (module formation) (mode ?m) (in-control TRUE) (w-formation 1.0)
                 (reason (str-cat "follower in " ?m " mode: formation")))))

(defrule leader-navigation
  "Leader, or not in a formation: the navigation module flies the mission."
  (logical
    (own (role ?role) (in-formation ?in))
    (test (or (neq ?role follower) (eq ?in FALSE)))
    (proposal (module navigation) (opinion TRUE)))
  =>
  (assert (claim (priority 200) (source leader-navigation)
                 (module navigation) (mode navigation) (in-control TRUE) (w-navigation 1.0)
                 (reason (str-cat (if (eq ?role leader) then "leader" else "no formation")
                                  ": navigation")))))

(defrule nothing-to-do
  "No module has an opinion (start-up, thesis: unattended mode): the autopilot flies."
  (logical (clock))
  =>
  (assert (claim (priority 0) (source nothing-to-do)
                 (module none) (mode unattended) (in-control FALSE) (action release)
                 (reason "no module has a proposal: autopilot flies its own plan"))))

(defrule select-decision
  "The highest-priority claim becomes the decision (ties: the rule name first in order)."
  (declare (salience -50))
  (logical
    (claim (priority ?p) (source ?s) (module ?mod) (mode ?mode) (in-control ?ic)
           (action ?a) (w-formation ?wf) (w-collision-avoidance ?wc) (w-navigation ?wn)
           (heading ?h) (altitude ?alt) (speed ?v) (reason ?r))
    (not (claim (priority ?q&:(> ?q ?p))))
    (not (claim (priority ?p) (source ?s2&:(< (str-compare ?s2 ?s) 0)))))
  =>
  (assert (decision (priority ?p) (source ?s) (module ?mod) (mode ?mode) (in-control ?ic)
                    (action ?a) (w-formation ?wf) (w-collision-avoidance ?wc)
                    (w-navigation ?wn) (heading ?h) (altitude ?alt) (speed ?v)
                    (reason ?r))))
