"""Recovery: the FMEA table, the recovery controller and its records, one responder per solution."""
