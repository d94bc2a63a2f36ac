"""Slave-side control: TDE impedance, seed 002 admittance, safety layer."""
