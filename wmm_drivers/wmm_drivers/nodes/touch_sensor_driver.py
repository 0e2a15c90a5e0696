"""touch_sensor_driver: touch-sensor board -> TOUCH_SENSOR_RAW and TRACKING_ERROR (Eq. 48).

Every sample is published on both topics; a reading outside its calibrated range (lost contact,
rail count, ADC full-scale mismatch) is published with ``in_range = false`` and a TrackingError of
zeros with ``valid = false`` -- never a value the controllers would chase -- and a WARN diagnostic;
so is every sample of a board that reports a hardware fault (ERROR diagnostic, driver_base).
"""
from __future__ import annotations

import math
from dataclasses import fields

from wmm_msgs.msg import TouchSensorRaw, TrackingError

from wmm_control import topics
from wmm_drivers import conversions as C
from wmm_drivers import protocol as P
from wmm_drivers.nodes.driver_base import OK, WARN, BoardDriver, run

_CAL_DOC = {
    'adc_max': 'full-scale ADC count',
    'rotary_1_offset': 'rotary pot 1 angle at count 0 [rad]', 'rotary_1_gain': 'rotary pot 1 [rad/count]',
    'rotary_2_offset': 'roller arm angle at count 0 [rad]', 'rotary_2_gain': 'roller arm pot [rad/count]',
    'linear_offset': 'd_e at count 0 [m]', 'linear_gain': 'linear pot [m/count]',
    'roller_radius': 'roller radius r_r of Eq. 48 [m]',
    'rotary_1_range': 'valid angle_rotary_1 [low, high] [rad]', 'linear_range': 'valid d_e [low, high] [m]',
    'contact_range': 'roller arm angles with the roller in contact [low, high] [rad]',
}


class TouchSensorDriver(BoardDriver):
    BOARD = P.BoardKind.TOUCH
    DEFAULT_PORT = '/dev/wmm_touch'
    NODE_NAME = topics.TOUCH_SENSOR_DRIVER

    def declare_driver_parameters(self):
        default = C.TouchSensorCalibration()
        for f in fields(default):
            self._declare(f'calibration.{f.name}', getattr(default, f.name), _CAL_DOC[f.name])
        self.cal = default
        self.published = 0
        self.invalid = 0
        self.last_reason = ''

    def create_interfaces(self):
        self.raw_pub = self.create_publisher(TouchSensorRaw, topics.local(topics.TOUCH_SENSOR_RAW), topics.QOS_DEPTH)
        self.err_pub = self.create_publisher(TrackingError, topics.local(topics.TRACKING_ERROR), topics.QOS_DEPTH)

    def configure_driver(self):
        kw = {}
        for f in fields(C.TouchSensorCalibration):
            v = self.p(f'calibration.{f.name}')
            kw[f.name] = tuple(v) if isinstance(v, (list, tuple)) or hasattr(v, 'tolist') else v
            if f.name.endswith('_range') and len(kw[f.name]) != 2:
                raise ValueError(f'calibration.{f.name} must have 2 elements')
        self.cal = C.TouchSensorCalibration(**kw)   # validates: ValueError names the field

    def handle_sample(self, msg: P.TouchSample):
        cal = self.cal
        reading = C.touch_sensor_from_adc(msg.adc_rotary_1, msg.adc_rotary_2, msg.adc_linear, cal)
        if self.board_fault:
            reading = reading._replace(in_range=False, reason=f'board fault: {self.board_fault}')
        elif msg.adc_max != cal.adc_max:
            reading = reading._replace(in_range=False, reason=f'board ADC full scale {msg.adc_max} != '
                                       f'calibration.adc_max {cal.adc_max}')
        stamp = self.sample_stamp          # when the board took it (device clock)
        raw = TouchSensorRaw()
        raw.header.stamp = stamp
        raw.header.frame_id = topics.TORCH_FRAME
        raw.sequence = msg.sequence
        raw.device_time_us = msg.device_time_us
        raw.adc_rotary_1, raw.adc_rotary_2, raw.adc_linear = msg.adc_rotary_1, msg.adc_rotary_2, msg.adc_linear
        raw.adc_max = msg.adc_max
        finite = lambda x: x if math.isfinite(x) else 0.0   # NaN only on an invalid reading
        raw.angle_rotary_1 = finite(reading.angle_rotary_1)
        raw.angle_rotary_2 = finite(reading.angle_rotary_2)
        raw.displacement_linear = finite(reading.displacement)
        raw.in_range = reading.in_range
        err = TrackingError()
        err.header = raw.header
        e = C.tracking_error_from_reading(reading, cal)
        if not all(math.isfinite(x) for x in e):
            e, reading = (0.0, 0.0, 0.0), reading._replace(in_range=False, reason='Eq. 48 gave a non-finite value')
            raw.in_range = False
        err.e1, err.e2, err.e3 = e
        err.valid = reading.in_range
        self.published += 1
        if not reading.in_range:
            self.invalid += 1
            self.last_reason = reading.reason
        else:
            self.last_reason = ''
        self.raw_pub.publish(raw)
        self.err_pub.publish(err)

    def reset_stream_state(self):
        self.last_reason = ''

    def driver_status(self):
        if self.last_reason:
            return WARN, f'reading out of range (published valid=false): {self.last_reason}'
        return OK, 'streaming, roller in contact'

    def driver_values(self):
        return [('samples_published', str(self.published)), ('samples_invalid', str(self.invalid)),
                ('roller_radius_m', f'{self.cal.roller_radius:.5f}')]


def main(args=None):
    run(TouchSensorDriver, args)


if __name__ == '__main__':
    main()
