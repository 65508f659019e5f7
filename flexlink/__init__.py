"""flexlink: a MuJoCo 4 testbed for flexible-link manipulators with piezoelectric sensing and
actuation. Layers (bottom to top): beam physics and analytic modes, link discretizations,
rigs, instruments, controllers, the experiment loop, outputs, front ends."""

__version__ = "0.1.0"
