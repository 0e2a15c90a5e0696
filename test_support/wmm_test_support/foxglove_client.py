"""A minimal Foxglove WebSocket client for the tests (the `websockets` package, sync API):
collect the advertised channels, subscribe to some, receive their binary message frames."""
import json
import struct
import time

from websockets.sync.client import connect

SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
OP_MESSAGE_DATA = 0x01


class ViewClient:
    def __init__(self, url: str, open_timeout: float = 10.0):
        self.ws = connect(url, subprotocols=SUBPROTOCOLS, open_timeout=open_timeout, max_size=None)
        self.channels = {}            # topic -> advertised channel dict
        self.server_info = None
        self.messages = {}            # topic -> [(log_time_ns, payload bytes)]
        self._subs = {}               # subscription id -> topic

    def _handle(self, frame) -> None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg.get('op') == 'serverInfo':
                self.server_info = msg
            elif msg.get('op') == 'advertise':
                for ch in msg['channels']:
                    self.channels[ch['topic']] = ch
            elif msg.get('op') == 'unadvertise':
                ids = set(msg['channelIds'])
                self.channels = {t: c for t, c in self.channels.items() if c['id'] not in ids}
        elif frame and frame[0] == OP_MESSAGE_DATA:
            sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
            topic = self._subs.get(sub_id)
            if topic is not None:
                self.messages.setdefault(topic, []).append((log_time, bytes(frame[13:])))

    def pump_until(self, predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f'timed out after {timeout:.0f} s waiting for {what}; advertised: '
                                   f'{sorted(self.channels)}; received: '
                                   f'{ {t: len(m) for t, m in self.messages.items()} }')
            try:
                self._handle(self.ws.recv(timeout=min(left, 0.5)))
            except TimeoutError:
                pass

    def subscribe(self, topics) -> None:
        subs = []
        for topic in topics:
            sub_id = len(self._subs) + 1
            self._subs[sub_id] = topic
            subs.append({'id': sub_id, 'channelId': self.channels[topic]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def close(self) -> None:
        self.ws.close()
