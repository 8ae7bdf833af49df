"""The paper's classical controllers as policies with SB3's predict interface."""
