"""AccelCal calibration engine: pure numpy/scipy (no Qt, no devices)."""
