"""Sim and real agreement (`evo0-eval agree`): `match` pairs the two sides' cells,
`metrics` scores how well they agree, `render` prints it."""
