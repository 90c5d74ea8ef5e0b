"""The model-based test's parts (issue 21, section 3): protocols drawn across the feature
matrix (`protocols`), the independent model of what must be stored (`model`), drivers of the
real faces through their public entry points (`faces`) and the checks of every view
(`views`). `tests/test_model_based.py` is the state machine that joins them."""
