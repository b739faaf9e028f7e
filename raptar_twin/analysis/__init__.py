"""Results from records, no MuJoCo: the metrics of Tables V-VII (MAE, RMSE, Pearson rho,
SNR, peak direction, repeat-scan MAE), the report (``report.md`` and its figures, which are also
returned as matplotlib Figures) and the reference-pattern CSV format."""
