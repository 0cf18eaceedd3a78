"""Certificates: LMIs (cvxpy + Clarabel) and trajectory checks for adaptive laws."""
