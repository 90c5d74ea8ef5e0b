"""MuJoCo twins of the protocol tasks, scored by the same schema as the operator backend.

Scenes live one per file in `scenes/`, disturbances one per file in `disturbances/`; both
register themselves by name (see `registry`). Headless rendering: `gl.ensure_gl_backend()`.
"""
