"""sysid: identify simulator parameters from logs or the documents' figures, by gradient, on a CPU.

  fit    - bounded reparameterisation, Levenberg-Marquardt, Gauss-Newton statistics
  paper  - residuals against the documents' reported figures (T1; G1 and G3)
"""
