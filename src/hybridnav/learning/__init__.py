"""Learning: SAC (SBX), behavior cloning, demonstrations, and the deployable numpy policy."""
