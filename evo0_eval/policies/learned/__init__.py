"""Small sim-trained policies (`learned:` URIs): perception models trained here on oracle
demos, driving a scripted controller. Labelled as sim-trained models, never as Evo-0 or pi0.
Torch is imported only when one is built or trained."""
