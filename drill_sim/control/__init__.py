"""Feedback control of the rig: control laws on the encoder angles, closed loops in-process."""
