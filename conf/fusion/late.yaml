# Late fusion (eq. 5-7): every robot forecasts from its own scans; forecasts are shared, warped
# and fused by element-wise max (the paper's "late") or by uncertainty (eq. 10-11).
mode: late
aggregates: [max, uncertainty]
