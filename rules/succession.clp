;;; succession.clp - one formation, always: the leader is the best-ranked aircraft heard.
;;;
;;; The radio frames carry position and motion, no role, so "alive" can only mean "heard".
;;; The rule is therefore: the leader of a formation is the best-ranked aircraft of the
;;; succession list (succession (order)) that is heard, or this aircraft. Every aircraft
;;; applies it on its own; with one list and one radio picture they all pick the same one.
;;;
;;; * Lost leader: the current leader silent longer than leader-lost-s. A follower then
;;;   follows the next aircraft in the list heard within leader-lost-s. This aircraft elects
;;;   itself only when every better-ranked aircraft is silent longer than a rank-dependent
;;;   timeout: the one just ahead of it leader-lost-s, each rank further ahead one
;;;   succession-grace-s more. So the k-th successor of a lost leader elects itself after
;;;   leader-lost-s + (k - 1) * succession-grace-s: with a working link the first successor
;;;   is heard before the second would act, and in a total blackout the successors do not
;;;   all elect themselves in the same tick.
;;; * Yield and rejoin: an aircraft ranked better than the current leader (this aircraft
;;;   included, when it leads) that has been heard with fresh data (age <= leader-stale-s)
;;;   for rejoin-confirm-s takes the lead back: the old leader coming back leads again, a
;;;   self-elected leader becomes a follower, and partitions that heal merge on the
;;;   best-ranked aircraft. A lossy link only ever delays the confirmation; while a better
;;;   rank's confirmation runs, no worse one is taken instead (one switch, not one per rank).
;;; * The operator's change-leader re-ranks (operator.clp: request rank-first): the chosen
;;;   aircraft is rank 0 of the list, so this rule keeps it as leader.
;;;
;;; A change is asked of the supervisor with (request (kind change-leader) (value ?id)
;;; (reason ...)) -> Decision.new_leader_id; if that is this aircraft it flies navigation at
;;; once, before the role switch arrives.
;;; State: (leadership (lost-leader) (elected)), (fresh-since (id) (since)).

(deftemplate fresh-since "Since when a peer has been heard with fresh data (age <= leader-stale-s)."
  (slot id (type INTEGER))
  (slot since (type FLOAT)))

(deffacts succession-state
  (leadership))

(defrule peer-turns-fresh
  "A peer's data is fresh: start its confirmation clock."
  (declare (salience 70))
  (clock (now ?now))
  (config (leader-stale-s ?stale))
  (heard (id ?id) (age ?age&:(<= ?age ?stale)))
  (not (fresh-since (id ?id)))
  =>
  (assert (fresh-since (id ?id) (since ?now))))

(defrule peer-turns-stale
  "A peer's data is stale (or it is not heard at all): its confirmation starts over."
  (declare (salience 70))
  (config (leader-stale-s ?stale))
  ?f <- (fresh-since (id ?id))
  (not (heard (id ?id) (age ?age&:(<= ?age ?stale))))
  =>
  (retract ?f))

(deffunction heard-age (?id)
  "Seconds since aircraft ?id was last heard (1.0e9: never)."
  (bind ?age 1.0e9)
  (do-for-fact ((?h heard)) (eq ?h:id ?id) (bind ?age ?h:age))
  (return ?age))

(deffunction heard-back (?id ?now ?confirm)
  "Aircraft ?id has been heard with fresh data for at least ?confirm seconds."
  (return (any-factp ((?f fresh-since))
                     (and (eq ?f:id ?id) (>= (- ?now ?f:since) ?confirm)))))

(deffunction heard-fresh (?id)
  "Aircraft ?id is heard with fresh data (its confirmation clock runs)."
  (return (any-factp ((?f fresh-since)) (eq ?f:id ?id))))

(deffunction may-elect-self (?order ?me ?lost ?grace)
  "Every aircraft ranked before ?me is silent longer than its rank-dependent timeout."
  (bind ?r-me (member$ ?me ?order))
  (loop-for-count (?j 1 (- ?r-me 1)) do
    (if (<= (heard-age (nth$ ?j ?order)) (+ ?lost (* (- ?r-me ?j 1) ?grace))) then
      (return FALSE)))
  (return TRUE))

(deffunction best-leader (?order ?me ?cur ?now ?lost ?grace ?confirm)
  "Who this aircraft should follow (?me: lead); ?cur when nothing is to change."
  (bind ?r-me (member$ ?me ?order))
  (bind ?r-cur (member$ ?cur ?order))
  (if (or (not ?r-me) (not ?r-cur)) then (return ?cur))
  (loop-for-count (?i 1 (length$ ?order)) do
    (bind ?id (nth$ ?i ?order))
    (if (eq ?id ?me) then
      (if (or (<= ?r-me ?r-cur) (may-elect-self ?order ?me ?lost ?grace)) then
        (return ?me))
      (return ?cur))
    (if (< ?i ?r-cur) then
      ;; the best-ranked one heard fresh: once confirmed it leads; until then nobody
      ;; worse-ranked is taken instead (merging goes straight to it, not rank by rank)
      (if (heard-back ?id ?now ?confirm) then (return ?id))
      (if (heard-fresh ?id) then (return ?cur))
     else
      (if (<= (heard-age ?id) ?lost) then (return ?id))))
  (return ?cur))

(deffunction leader-change-reason (?order ?me ?cur ?best ?lost)
  "One line for the log: who leads now, and why."
  (bind ?who (if (eq ?best ?me) then "this aircraft" else (str-cat "aircraft " ?best)))
  (if (< (member$ ?best ?order) (member$ ?cur ?order)) then
    (return (str-cat ?who " (rank " (- (member$ ?best ?order) 1) ") is heard again, ranked "
                     "before leader " ?cur ": it leads")))
  (return (str-cat "leader " ?cur " lost (silent " (format nil "%.1f" (heard-age ?cur))
                   " s > " (format nil "%.1f" ?lost) " s): " ?who " is the best-ranked aircraft heard, it leads")))

(defrule follow-best-ranked
  "The leader is the best-ranked aircraft heard, or this aircraft: switch when it is not."
  (declare (salience 60))
  (clock (now ?now))
  (config (leader-lost-s ?lost) (succession-grace-s ?grace) (rejoin-confirm-s ?confirm))
  (own (id ?me) (role ?role&leader|follower) (in-formation TRUE))
  (succession (order $?order&:(> (length$ ?order) 0)))
  (not (request (kind change-leader)))  ; the operator's change this tick goes first
  =>
  (bind ?cur nil)
  (if (eq ?role leader) then
    (bind ?cur ?me)
   else
    ;; a leader never heard of is not lost: wait for it (no leader fact yet)
    (do-for-fact ((?l leader)) TRUE (bind ?cur ?l:id)))
  (if (neq ?cur nil) then
    (bind ?best (best-leader ?order ?me ?cur ?now ?lost ?grace ?confirm))
    (bind ?found (find-fact ((?f leadership)) TRUE))
    (if (and (neq ?best ?cur) (> (length$ ?found) 0)) then
      (modify (nth$ 1 ?found) (lost-leader ?cur) (elected ?best))
      (assert (request (kind change-leader) (value ?best)
                       (reason (leader-change-reason ?order ?me ?cur ?best ?lost)))))))

(defrule operator-change-leader-reranks
  "The operator's change-leader re-ranks: the chosen aircraft becomes rank 0 of the list, so
  the best-ranked rule keeps it as leader (operator.clp makes the change itself)."
  (declare (salience 110))
  (operator-command (command change-leader) (argument ?id&:(integerp ?id)&:(>= ?id 0)))
  =>
  (assert (request (kind rank-first) (value ?id)
                   (reason "the operator's change-leader"))))

(defrule elected-self-navigation
  "This aircraft was elected leader: fly the mission until the role switch arrives."
  (logical
    (own (id ?me) (role follower))
    (leadership (elected ?me))
    (proposal (module navigation) (opinion TRUE)))
  =>
  (assert (claim (priority 650) (source elected-self-navigation)
                 (module navigation) (mode navigation) (in-control TRUE) (w-navigation 1.0)
                 (reason "elected leader after the leader was lost: navigation"))))

(defrule election-applied
  "The supervisor now follows the elected leader (or this aircraft leads): done."
  (declare (salience 60))
  (or (and (leadership (elected ?id&~nil)) (leader (id ?id)))
      (and (leadership (elected ?id&~nil)) (own (id ?id) (role leader))))
  ?l <- (leadership (elected ?id))
  =>
  (modify ?l (elected nil)))
