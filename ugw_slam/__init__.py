"""UGW-SLAM: plate mapping and localisation with ultrasonic guided (Lamb) waves."""
