# Raw potentiometer readings of the touch sensor (paper Fig. 6/7, Sec. 5.1.1), as sampled by the
# touch-sensor board, plus the calibrated quantities they give. Eq. 48 turns these into E_T.
std_msgs/Header header

uint32 sequence               # board sample counter (wraps); gaps mean lost samples
uint32 device_time_us         # board clock at sampling [us] (wraps)

# ADC counts (0 .. adc_max) of the three potentiometers
uint16 adc_rotary_1           # rotary pot at O1: angle of the sensor arm, gives e3
uint16 adc_rotary_2           # rotary pot at O3: roller arm angle (contact check)
uint16 adc_linear             # linear pot: slider displacement d_e
uint16 adc_max                # full-scale count of the ADC (e.g. 4095 for 12 bit)

# calibrated values (offset/gain/roller radius from the driver's calibration parameters)
float64 angle_rotary_1        # [rad] angle(O1E, O1O3); e3 = angle_rotary_1 - pi/2 (Eq. 48)
float64 angle_rotary_2        # [rad]
float64 displacement_linear   # [m]   d_e of Eq. 48

bool in_range                 # false: a reading is outside its calibrated range (e.g. lost contact)
