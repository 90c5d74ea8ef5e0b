"""MuJoCo twins of the protocol tasks, scored by the same schema as the operator backend.

Headless rendering uses EGL unless the user chose otherwise; the variable must be set before
`mujoco` is first imported, which is why it is set here, on importing the package.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
