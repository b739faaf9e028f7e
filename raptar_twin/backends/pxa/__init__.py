"""The Keysight PXA: the SCPI value types, limits and sweep-time model (no pyvisa), the
driver (the only module importing pyvisa), the virtual PXA that plays the instrument on the twin,
its raw-socket server, and the pyvisa-sim description in ``sims/``."""
