"""BARN (Perille et al. 2020): its worlds, the challenge's protocol and score, and hybridnav's navigators on it."""
