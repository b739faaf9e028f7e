"""Many campaigns at once, on the twin: reproduce (the paper's Tables V-VII side by side
with the twin), the Monte-Carlo uncertainty budget on Dask, and the corner-reflector self-test.
They return results and write their own reports; the CLI prints them."""
