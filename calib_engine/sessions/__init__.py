"""Reading and writing recordings: the first stage of the data flow.

A session file (or any text table, MAT file or pose-means table a user brings) becomes a
``Recording`` (time, acceleration in g, temperature) or a list of poses; the writer is the other
direction. Holds layout sniffing, preambles, column choice, the body parsers (numpy's exact one,
the optional pyarrow one, MAT v4/v5), pose tables and the session writer.
May import: numpy, scipy, ``calib_engine.support``, ``calib_engine.poses``; never Qt or devices.
"""
