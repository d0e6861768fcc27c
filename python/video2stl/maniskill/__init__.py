"""ManiSkill3 integration: the STL reward in PPO training on the paper's four manipulation tasks.

Paper Sec. 5.2 and the appendix "Robot Manipulation". Modules, in the order a signal flows:
``tasks`` (the four tasks and the appendix "Hyperparameters" settings), ``signals`` (ManiSkill
state -> the grounded predicates' signals), ``vector_env`` (CPU ManiSkill envs vectorised over
processes, and the signal info wrapper for any ManiSkill env), ``reward_wrapper`` (the
two-timescale STL reward of Sec. 4.6 on a vector env). Importing this package imports neither
torch nor ManiSkill; the modules that need them import them.
"""
