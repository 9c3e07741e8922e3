"""sysid: identify simulator parameters from logs or the documents' figures, by gradient, on a CPU.

  fit          - bounded reparameterisation, Levenberg-Marquardt (one compiled loop or step by step),
                 Gauss-Newton statistics
  experiments  - what each logged protocol predicts, and the noise-weighted residual of a set of logs
  logs         - the bench-log format (CSV + JSON sidecar)
  plots        - measured vs predicted and the residuals of a fit, one PNG per log
  paper        - residuals against the documents' reported figures (T1; G1 and G3)
"""
