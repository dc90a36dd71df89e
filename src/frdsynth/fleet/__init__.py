"""Fleet design (issue #11): a seeded population of dual-stage HDD drives that vary as manufactured units
do, a control-relevant distance between their frequency responses, and k-medoids clustering of the fleet
into groups that share one controller."""
