"""Layer 6: MuJoCo's step stages as the loop uses them; the only module that calls them.

Physics runs at the rig's timestep dt inside MuJoCo (``mj_step`` with several substeps between
sample instants). A sample instant needs the positions, site frames and sensordata of the state
at t, which ``mj_step`` leaves those of its last substep's start: its forward pass
(``mj_step1``) computes them once for the sample and for the step that follows, which is
finished (``mj_step2``'s stages) with the commands the instant set.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import mujoco
import numpy as np

from flexlink import divergence


class Stepping:
    """The physics steps of one rig's run, up to each sample instant and through it."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self.model, self.data, self.dt = model, data, model.opt.timestep
        self.acc_sensors = bool(np.any(model.sensor_needstage == mujoco.mjtStage.mjSTAGE_ACC))
        # mj_step = mj_step1 + mj_step2 for these integrators (not for RK4)
        self.split = model.opt.integrator in (mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICIT,
                                              mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
        self.finish = self.finisher()
        self.step = 0  # physics steps taken
        self.next = 0  # the physics step of the next sample instant
        self.open = False  # mj_step1 done at the current state, its step to be finished

    def finisher(self) -> Callable[[], None]:
        """The rest of a step begun by a sample instant's ``mj_step1``: ``mj_step2``, less its
        acceleration-stage sensors where the model has some (their sample at t is taken, and
        the step does not need them; the state that follows is the same bit for bit)."""
        m, d = self.model, self.data
        if not self.acc_sensors:
            return partial(mujoco.mj_step2, m, d)
        stage, check, velocities = mujoco.mj_forwardSkip, mujoco.mj_checkAcc, int(mujoco.mjtStage.mjSTAGE_VEL)
        integrate = mujoco.mj_Euler if m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER else mujoco.mj_implicit

        def finish() -> None:
            stage(m, d, velocities, 1)  # an int: pybind's enum conversion costs more than the call
            check(m, d)
            integrate(m, d)

        return finish

    def forward(self, sensordata: bool) -> Callable[[], None]:
        """The forward pass of a sample instant (``sensordata``: whether a sensor is read from
        MuJoCo's sensordata then), which begins its step (finished in ``advance``):
        ``mj_step1``, or where such a sensor may read the acceleration under the commands held
        until t, ``mj_forward``, which is mj_step1's stages and that one in one call (without
        mj_step1's checks of qpos and qvel: a value gone bad shows in qacc, which the finisher
        checks); ``mj_forward`` for the other integrators."""
        accelerations = self.acc_sensors and sensordata
        return partial(mujoco.mj_forward if accelerations or not self.split else mujoco.mj_step1, self.model, self.data)

    def reset(self) -> None:
        """Back to qpos0 at rest at step 0."""
        mujoco.mj_resetData(self.model, self.data)
        self.step, self.next, self.open = 0, 0, False

    def begin(self, instant: Callable[[int], int]) -> None:
        """The sample instant at step 0: ``instant(step)`` runs an instant, its forward pass
        (``forward``) first, and returns the step of the next one."""
        self.next = instant(0)
        self.open = self.split

    def advance(self, target: int, instant: Callable[[int], int], check: Callable[[list, float], None]) -> None:
        """Step to physics step ``target``, running ``instant`` at every sample instant reached
        on the way, the last one included; ``check(messages, t)`` sees MuJoCo's warnings."""
        m, d, step, finish, dt = self.model, self.data, mujoco.mj_step, self.finish, self.dt
        with divergence.Watch() as watch:
            messages = watch.messages
            k, following, open_ = self.step, self.next, self.open
            try:
                while k < target:
                    n = (following if following < target else target) - k
                    if open_:  # the sample instant's step1 stands: finish its step
                        finish()
                        open_ = False
                        if n > 1:
                            step(m, d, nstep=n - 1)
                    else:
                        step(m, d, nstep=n)
                    if messages:
                        check(messages, (k + n) * dt)
                    k = self.step = k + n
                    if k == following:
                        following = instant(k)
                        open_ = self.split
            finally:
                self.next, self.open = following, open_
            if messages:  # from the last sample instant's mj_step1
                check(messages, self.step * dt)
