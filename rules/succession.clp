;;; succession.clp - when the leader is lost, the next aircraft in the succession list leads.
;;;
;;; "Lost" is leader data older than leader-lost-s (longer than the stale threshold that
;;; starts the hold). The next alive aircraft after the lost leader in (succession (order))
;;; is elected (alive: this aircraft, or a peer heard within leader-lost-s), and the
;;; supervisor is asked to re-form around it (request change-leader -> Decision.new_leader_id).
;;; If that is this aircraft it flies navigation at once, before the role switch arrives.
;;; State: (leadership (lost-leader) (elected)).

(deffacts succession-state
  (leadership))

(deffunction aircraft-alive (?id ?me ?lost-s)
  "This aircraft, or a peer heard within ?lost-s seconds."
  (or (eq ?id ?me)
      (any-factp ((?p peer)) (and (eq ?p:id ?id) (<= ?p:age ?lost-s)))))

(deffunction next-leader (?order ?old ?me ?lost-s)
  "First alive aircraft after ?old in ?order, wrapping round; nil when none."
  (bind ?n (length$ ?order))
  (bind ?start (member$ ?old ?order))
  (if (not ?start) then (bind ?start 0))
  (loop-for-count (?k 1 ?n) do
    (bind ?i (+ (mod (+ (- ?start 1) ?k) ?n) 1))
    (bind ?id (nth$ ?i ?order))
    (if (and (neq ?id ?old) (aircraft-alive ?id ?me ?lost-s)) then (return ?id)))
  (return nil))

(defrule leader-lost-elect-successor
  (declare (salience 60))
  (own (id ?me) (role follower) (in-formation TRUE))
  (config (leader-lost-s ?lost))
  (leader (id ?old) (age ?age&:(> ?age ?lost)))
  (succession (order $?order&:(> (length$ ?order) 0)))
  ?l <- (leadership (lost-leader ?prev&:(neq ?prev ?old)))
  =>
  (bind ?next (next-leader ?order ?old ?me ?lost))
  (modify ?l (lost-leader ?old) (elected ?next))
  (if (neq ?next nil) then
    (assert (request (kind change-leader) (value ?next)))))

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
