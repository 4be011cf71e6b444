"""acados first, torch second, in one process (a bench worker running mpc-only then hybrid):
BLASFEO's globally loaded symbols must not break torch (this segfaulted before the fix)."""

from __future__ import annotations

import subprocess
import sys

CODE = """
import numpy as np
from riskplan.planning.refine import AcadosRefiner
AcadosRefiner()
from riskplan.primitives import load_model
m = load_model()
q = np.zeros((4, 8)); q[:, 3] = 10.0; q[:, 5] = 30.0
print(m.predict(q, out_of_domain="ignore").shape)
"""


def test_torch_after_acados_in_one_process():
    proc = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "(4, 31, 5)" in proc.stdout
