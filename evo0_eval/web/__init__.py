"""The web console and REST API (`evo0-eval serve`): a third face of the operator backend,
beside the terminal session and the policy router. FastAPI and Jinja2 are imported only
here, so `evo0-eval --help` never pays for them."""
