"""The production side of AccelCal: what a calibration becomes after it is solved.

The record store (SQLite embedded, PostgreSQL shared) behind the device history, the batch
runner, the HTML reports and certificates, the text summary and the benchmarks of these. Kept
apart from the calibration core (models, detection, solvers, quality, file formats) so the core
stays easy to see; everything here imports the core, never the other way round.
"""
