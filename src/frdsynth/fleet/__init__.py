"""Fleet design (issue #11): a seeded population of dual-stage HDD drives that vary as manufactured units
do, a control-relevant distance between their frequency responses, and k-medoids clustering of the fleet
into groups that share one controller.

Beside the fleet run (:mod:`.workflow`): given controllers checked on a population (:mod:`.check`), new
units served from a fleet's clusters (:mod:`.assign`), leave-one-out folds of measured units
(:mod:`.leave_one_out`) and the batched path for very large populations (:mod:`.batched`), all on the same
runner (:mod:`.runner`) and result store (:mod:`.store`)."""
