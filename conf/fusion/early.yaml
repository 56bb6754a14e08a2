# Early fusion (eq. 3-4): neighbours' scans are fused into the input. Evaluated alone (the
# paper's "early") and with forecasts shared and fused by uncertainty (CoopUQ's predictor).
mode: early
aggregates: [none, uncertainty]
