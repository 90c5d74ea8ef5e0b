"""What the learned perception models predict: the step-0 labels a demo episode stores
(`backends/sim/demos.py` writes them, `train.py` fits them, `model.py` outputs them). The
policy side owns the names, so the recorder imports them from here and not the reverse."""

LABELS = ("pick_x", "pick_y", "pick_z", "grasp_z", "place_x", "place_y", "place_z")
