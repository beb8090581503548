;;; failsafe.clp - what to do when data is late, wrong or missing.
;;;
;;; Stale leader (follower in formation): hold the leader's last heading (at the follower's
;;; hold-altitude: its slot's height and join layer off the leader's level) for hold-s, then
;;; loiter for loiter-s, then return home (ArduPilot's plane follower holds, then returns
;;; home). Fresh leader data during hold or loiter ends the chain; return home is latched
;;; until the operator's "resume". Own telemetry stale: stop commanding (the autopilot falls
;;; back to its own plan). Geofence breach or low battery: return home (latched).
;;; State: (leader-failsafe (stage) (since)), (return-home (active) (cause) (since)).

(deffacts failsafe-state
  (leader-failsafe (stage none))
  (return-home (active FALSE)))

(defrule leader-stale-hold
  "Leader data went stale: start holding its last heading."
  (declare (salience 50))
  (clock (now ?now))
  (config (leader-stale-s ?stale))
  (own (role follower) (in-formation TRUE))
  (leader (age ?age&:(> ?age ?stale)))
  ?fs <- (leader-failsafe (stage none))
  =>
  (modify ?fs (stage hold) (since ?now)))

(defrule leader-hold-to-loiter
  "Held the heading for hold-s: loiter."
  (declare (salience 50))
  (clock (now ?now))
  (config (hold-s ?hold))
  ?fs <- (leader-failsafe (stage hold) (since ?t&:(>= (- ?now ?t) ?hold)))
  =>
  (modify ?fs (stage loiter) (since ?now)))

(defrule leader-loiter-to-home
  "Loitered for loiter-s and the leader is still stale: return home."
  (declare (salience 50))
  (clock (now ?now))
  (config (loiter-s ?loiter))
  ?fs <- (leader-failsafe (stage loiter) (since ?t&:(>= (- ?now ?t) ?loiter)))
  ?rh <- (return-home (active FALSE))
  =>
  (modify ?fs (stage return_home) (since ?now))
  (modify ?rh (active TRUE) (since ?now) (cause "leader data stale")))

(defrule leader-recovered
  "Leader data is fresh again during hold or loiter: back to formation."
  (declare (salience 50))
  (config (leader-stale-s ?stale))
  (leader (age ?age&:(<= ?age ?stale)))
  ?fs <- (leader-failsafe (stage hold|loiter))
  =>
  (modify ?fs (stage none) (since 0.0)))

(defrule leader-failsafe-ends-off-formation
  "Hold or loiter ends when this aircraft is no longer a follower in formation."
  (declare (salience 50))
  (own (role ?role) (in-formation ?in))
  (test (or (neq ?role follower) (eq ?in FALSE)))
  ?fs <- (leader-failsafe (stage hold|loiter))
  =>
  (modify ?fs (stage none) (since 0.0)))

(defrule hold-leader-heading
  (logical
    (leader-failsafe (stage hold))
    (leader (heading ?h) (hold-altitude ?alt) (speed ?v)))
  =>
  (assert (claim (priority 600) (source hold-leader-heading)
                 (module failsafe) (mode failsafe) (in-control TRUE) (action hold_heading)
                 (heading ?h) (altitude ?alt) (speed ?v)
                 (reason "leader data stale: holding the leader's last heading"))))

(defrule loiter
  (logical (leader-failsafe (stage loiter)))
  =>
  (assert (claim (priority 600) (source loiter)
                 (module failsafe) (mode failsafe) (in-control TRUE) (action loiter)
                 (reason "leader data still stale: loitering"))))

(defrule own-telemetry-stale
  "Own telemetry stale: nothing we command can be trusted; the autopilot flies its plan."
  (logical
    (config (telemetry-stale-s ?limit))
    (own (telemetry-age ?age&:(> ?age ?limit))))
  =>
  (assert (claim (priority 900) (source own-telemetry-stale)
                 (module none) (mode failsafe) (in-control FALSE) (action release)
                 (reason "own telemetry stale: supervisor stopped commanding"))))

(defrule geofence-breach
  (declare (salience 50))
  (clock (now ?now))
  (own (geofence-breach TRUE))
  ?rh <- (return-home (active FALSE))
  =>
  (modify ?rh (active TRUE) (since ?now) (cause "geofence breach")))

(defrule low-battery
  (declare (salience 50))
  (clock (now ?now))
  (config (low-battery-percent ?low))
  (own (battery-percent ?b&:(>= ?b 0.0)&:(< ?b ?low)))
  ?rh <- (return-home (active FALSE))
  =>
  (modify ?rh (active TRUE) (since ?now) (cause "low battery")))

(defrule return-home
  (logical (return-home (active TRUE) (cause ?cause)))
  =>
  (assert (claim (priority 700) (source return-home)
                 (module failsafe) (mode failsafe) (in-control TRUE) (action return_home)
                 (reason (str-cat "returning home: " ?cause)))))

(defrule personal-space-on-the-way-home
  "Returning home with a peer in personal space: collision avoidance first. A fleet going home
   together converges on one point, each at its own bank limit; without this only emergency
   space (800) would outrank the return home. Home resumes once the peer is clear. Not for
   a leader: it dodges its own followers only inside emergency space (they keep clear of it)."
  (logical
    (return-home (active TRUE))
    (own (role ~leader))
    (exists (peer (zone personal)))
    (proposal (module collision_avoidance) (opinion TRUE)))
  =>
  (assert (claim (priority 750) (source personal-space-on-the-way-home)
                 (module collision_avoidance) (mode collision_avoidance) (in-control TRUE)
                 (w-collision-avoidance 1.0)
                 (reason "peer in personal space while returning home: collision avoidance"))))
