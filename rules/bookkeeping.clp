;;; bookkeeping.clp - time spent in each mode (thesis Figure 8.3), for the status report.
;;;
;;; At each tick the time since the previous tick is booked to the mode decided then (the
;;; aircraft flew that interval in that mode); then the new decision's mode is remembered.
;;; Runs after select-decision (salience -100). State: (mode-time), (mode-clock).

(deffacts mode-times
  (mode-time (mode unattended)) (mode-time (mode synchronization))
  (mode-time (mode maintain)) (mode-time (mode collision_avoidance))
  (mode-time (mode navigation)) (mode-time (mode failsafe))
  (mode-clock (mode unattended) (at nil)))

(defrule mode-clock-start
  (declare (salience -100))
  (clock (now ?now))
  (decision (mode ?m))
  ?c <- (mode-clock (at nil))
  =>
  (modify ?c (mode ?m) (at ?now)))

(defrule mode-time-accrue
  (declare (salience -100))
  (clock (now ?now))
  (decision (mode ?m))
  ?c <- (mode-clock (mode ?prev) (at ?t&~nil&:(> ?now ?t)))
  ?mt <- (mode-time (mode ?prev) (seconds ?s))
  =>
  (modify ?mt (seconds (+ ?s (- ?now ?t))))
  (modify ?c (mode ?m) (at ?now)))
