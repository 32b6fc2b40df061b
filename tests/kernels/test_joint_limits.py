"""The joint-limit kernel (``mirrorkit.kernels.joint_limits``): the brake's closed form against its
step-by-step reference, the brake table's bounds, and the interval with the table against the one
searched on every side (the table may only save work, never change the answer)."""

from __future__ import annotations

import numpy as np
import pytest

from mirrorkit.kernels import joint_limits as jl

H = 1e-3
# (vmax, amax the brake counts on, jmax the brake counts on, abox): the Panda's joint 1 with the
# torques in the motion (brake at half the acceleration, a soft jerk), its wrist, and a joint without.
JOINTS = [(2.173, 7.49, 57.8, 14.985), (2.607, 9.99, 4433.0, 19.98), (2.173, 14.985, 7492.5, 14.985)]
NO_TABLE = np.empty((2, 0, 0))


@pytest.mark.parametrize(("vmax", "amax", "jmax", "abox"), JOINTS)
def test_the_brakes_closed_form_is_its_step_by_step_reference(
    vmax: float, amax: float, jmax: float, abox: float
) -> None:
    rng = np.random.default_rng(1)
    for v, a in zip(rng.uniform(-vmax, vmax, 200), rng.uniform(-abox, abox, 200), strict=True):
        fast = jl.brake_peaks(v, a, amax, jmax * H, H)
        slow = jl.brake_peaks_slow(v, a, amax, jmax * H, H)
        np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(("vmax", "amax", "jmax", "abox"), JOINTS)
def test_the_brake_table_bounds_the_brake_from_every_state(
    vmax: float, amax: float, jmax: float, abox: float
) -> None:
    """From random states on and off the grid, the brake's own peaks are within the table's bound of
    the cell above (highest) and below (lowest), with the margin acceleration_bounds allows."""
    table = jl.brake_table(vmax, amax, jmax, H, abox)
    vg = vmax + H * abox
    rng = np.random.default_rng(2)
    nv, na = table.shape[1:]
    for v, a in zip(rng.uniform(-vg, vg, 3000), rng.uniform(-abox, abox, 3000), strict=True):
        hi, lo = jl.brake_peaks(v, a, amax, jmax * H, H)
        fi, fj = (v + vg) / (2 * vg) * (nv - 1), (a + abox) / (2 * abox) * (na - 1)
        up, down = (
            table[0, int(np.ceil(fi)), int(np.ceil(fj))],
            table[1, int(np.floor(fi)), int(np.floor(fj))],
        )
        assert hi <= up + 0.05 * abs(up) + H * vmax, (v, a, hi, up)
        assert lo >= down - 0.05 * abs(down) - H * vmax, (v, a, lo, down)


@pytest.mark.parametrize(("vmax", "amax", "jmax", "abox"), JOINTS)
def test_the_interval_with_the_table_is_the_one_searched_on_every_side(
    vmax: float, amax: float, jmax: float, abox: float
) -> None:
    """Random states near and far from both limits (within the joint's reach, so that the search
    runs): acceleration_bounds with the table gives the interval and causes it gives without."""
    table = jl.brake_table(vmax, amax, jmax, H, abox)
    reach = jl.reach(vmax, amax, jmax, H, abox)
    q_min, q_max = -1.0, 1.0
    rng = np.random.default_rng(3)
    searched = viable = 0
    for _ in range(4000):
        v = rng.uniform(-vmax, vmax)
        a = rng.uniform(-abox, abox)
        q = (
            rng.uniform(q_min, q_max)
            if rng.random() < 0.5
            else rng.choice([q_min, q_max]) - np.sign(rng.choice([q_min, q_max])) * rng.exponential(0.05)
        )
        q = float(np.clip(q, q_min, q_max))
        args = (q, v, a, q_min, q_max, vmax, amax, jmax, H, reach, reach, jmax * 1.0, abox)
        with_table = jl.acceleration_bounds(*args, table)
        without = jl.acceleration_bounds(*args, NO_TABLE)
        # From a viable state (the brake's own action keeps the joint within its limits: every
        # state the motion reaches), the same interval and causes. A random state may be past
        # viable (beyond what the brake can hold); there the search of every side collapses the
        # interval onto the brake's action, and the table leaves open a side whose own limit is
        # clear (harder braking away from the other): an interval that holds the search's.
        brake = jl.brake_action(v, a, amax, jmax * H, H)
        if jl._position_room(brake, q, v, amax, jmax * H, H, q_min, q_max) >= 0.0:
            assert with_table == without, (q, v, a, with_table, without)
            viable += 1
        else:
            assert with_table[0] <= without[0] <= without[1] <= with_table[1], (q, v, a, with_table, without)
        searched += int(jl.BY_POSITION in with_table[2:])
    assert searched > 100 and viable > 1000  # the position limit did bind in many of them
