"""Transport details kept apart from the nodes: the fixed-layout CDR codec and the raw
rcl readers.
"""
