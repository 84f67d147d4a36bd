"""The stages of ``crl-sb3 reproduce``, one module each, behind one [`Stage`][crl_sb3.reproduce.stages.protocol.Stage]
protocol; [`STAGES`][crl_sb3.reproduce.driver.STAGES] is their order."""
