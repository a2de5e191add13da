"""The board side of the loop: the calibration protocol (frames, CRC, bit-exact echo), the link
that writes a calibration and reads it back, verification of a board's corrected rests, and the
example firmware's build.

May import: ``devices`` transports and parsers, ``calib_engine``; never Qt or ``app``.
"""
