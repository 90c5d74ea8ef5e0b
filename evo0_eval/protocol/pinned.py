"""A pinned protocol (the canonical JSON a campaign stores) back as the validated model.

Apart from the YAML loader because every reader of a stored campaign (reports, the store's
checks) needs it and none needs YAML: importing the loader costs its parser and limits."""

from __future__ import annotations

import json

from evo0_eval.protocol.schema import Protocol


def protocol_from_json(text: str) -> Protocol:
    return Protocol.model_validate(json.loads(text))
