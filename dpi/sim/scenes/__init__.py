"""The paper's four scenes: sampling and scripted kinematic shapes."""
