"""Training and evaluation spread over Ray: cell actors feeding one learner, evaluation runs as tasks.

Ape-X's layout: each actor (:mod:`adqn.distributed.actor`) owns one simulated cell and a snapshot of the
policy, acts, and sends each finished episode (its observations and transitions) to the learner
(:mod:`adqn.distributed.learner`), which stores it in the run's replay, trains, checkpoints, and publishes
new weights every ``publish_every`` updates. Ray is an optional extra (``pip install 'adqn[distributed]'``);
nothing here imports it at module level, so the package imports without it.
"""
