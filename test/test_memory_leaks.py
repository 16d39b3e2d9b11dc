"""Native memory leaks in the per-step path (invisible to tracemalloc, seen in RSS).

A leak of tens of bytes per call is megabytes per minute at 1 kHz. Each check runs
in a fresh interpreter so nothing else allocates meanwhile; the bound is a fraction
of what the leak it guards against would add.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

CALLS = 200_000


def _rss_growth_mb(setup: str, call: str) -> float:
    code = textwrap.dedent(
        f"""
        def rss():
            for line in open("/proc/self/status"):
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
        {setup}
        for _ in range(5000):
            {call}
        before = rss()
        for _ in range({CALLS}):
            {call}
        print(rss() - before)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    return float(out.stdout.strip())


def test_quaternion_of_a_rotation_does_not_leak() -> None:
    # pin.Quaternion(R) leaked ~80 B per call: 200 000 calls would add ~15 MB.
    growth = _rss_growth_mb(
        "import numpy as np\n"
        "        from jem_controller.controller import quaternion_xyzw\n"
        "        R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])",
        "quaternion_xyzw(R)",
    )
    assert growth < 2.0, f"{growth:.1f} MB after {CALLS} calls"


def test_quaternion_values() -> None:
    import numpy as np
    import pinocchio as pin

    from jem_controller.controller import quaternion_xyzw

    R = pin.utils.rotate("z", 0.3) @ pin.utils.rotate("x", -1.2)
    q = quaternion_xyzw(R)
    assert np.array_equal(q, np.array(pin.Quaternion(R).coeffs()))  # the old formula
    np.testing.assert_allclose(pin.Quaternion(q[3], *q[:3]).matrix(), R, atol=1e-15)
