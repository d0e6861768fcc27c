"""Brax / MuJoCo MJX integration (paper Sec. 5.1, Appendix "Quadruped Locomotion"); needs the
``mjx`` extra (jax, brax, mujoco-mjx), imported only from this package."""
