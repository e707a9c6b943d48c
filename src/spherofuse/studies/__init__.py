"""Parameter studies: sweeps, sensitivity and calibration on Dask."""
