"""What is measured from a run: the rig's sensor chain (encoders, LVDTs, brake force),
signal processing, steady-state classes and cycle measures.
"""
