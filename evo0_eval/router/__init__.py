"""The policy router (`evo0-eval route`): a real robot keeps its own openpi client and talks
to the router as if it were the policy server; each call goes to the server of the policy
the campaign's running trial is scheduled for, so neither the robot side nor the operator
learns which policy runs. See `server.py` for the request path and `stats.py` for what is
stored with each trial."""
