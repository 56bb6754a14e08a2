# Middle fusion (the authors' later version): neighbours' encoded features, warped into the
# ego frame and fused by a learned gate.
mode: middle
aggregates: [none]
