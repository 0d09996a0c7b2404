"""How sure are we?  Uncertainty, identifiability and generalisation of a recovered cost mix.

One module per question about one subject's IOC result (``run_ioc``): ``bootstrap`` (confidence
intervals over resampled trials, and the Φ noise floor), ``profile`` (the range of each cost over
the mixes the data cannot reject), ``anchors`` (the pure costs and their edges as members of that
set), ``crossval`` (leave one posture out) and ``assess`` (all of them, as the CLI and the study
run them, with the reported intervals' rule); ``common`` holds what their tasks share.
"""
