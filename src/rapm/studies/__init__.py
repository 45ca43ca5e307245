"""Studies: what rapm does with many experiments — sweeps, tuning and its optimisers, the
tuned comparison, the fault study, the stability map, the paper's reproduction, the
benchmark (with its plain MuJoCo baseline loop), the integrators' accuracy contract and the
fairness rule. Each builds on :mod:`rapm.experiments` and returns results that
:mod:`rapm.results` writes; the CLI only parses, calls a study and writes."""
