"""MAVLink frames: where one ends, and the messages in it.

The one frame parser of the gcs. :func:`frame_length` reads a MAVLink 1 or 2
header (the tlog's record boundaries, :mod:`gcs.tlog`); :class:`FrameDecoder`
turns bytes (one frame, a tlog record's frame, a UDP datagram holding
several) into decoded messages of the generated
``pymavlink.dialects.v20.common`` dialect: one ``MAVLink`` object per decoder,
no ``mavutil`` globals, no environment variables. Frames with a bad CRC or
of a message id the dialect does not know are counted and dropped. A live
link (:meth:`gcs.link.Link.decode`) and a log reader decode with it alike.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from gcs.mavlink import GCS_COMPID, GCS_SYSID, Message

__all__ = ["V1_MAGIC", "V2_MAGIC", "FrameDecoder", "frame_length"]

V2_MAGIC = 0xFD
V1_MAGIC = 0xFE
_V2_OVERHEAD = 12  # magic, len, 2 flags, seq, sysid, compid, 3 msgid + 2 CRC
_V1_OVERHEAD = 8  # magic, len, seq, sysid, compid, msgid + 2 CRC
_SIGNATURE = 13
_SIGNED = 0x01  # incompat_flags: the frame carries a signature


def frame_length(data: bytes, offset: int = 0) -> int | None:
    """Length in bytes of the frame starting at ``data[offset]``.

    None when the header is cut short (more bytes are needed to tell).

    Raises
    ------
    ValueError
        ``data[offset]`` is not a MAVLink 1 or 2 start byte.
    """
    if offset >= len(data):
        return None
    magic = data[offset]
    if magic == V2_MAGIC:
        if offset + 3 > len(data):
            return None
        signed = data[offset + 2] & _SIGNED
        return _V2_OVERHEAD + data[offset + 1] + (_SIGNATURE if signed else 0)
    if magic == V1_MAGIC:
        if offset + 2 > len(data):
            return None
        return _V1_OVERHEAD + data[offset + 1]
    raise ValueError(f"0x{magic:02x} does not start a MAVLink frame")


class FrameDecoder:
    """Decode MAVLink 1/2 frames into messages (one dialect object).

    ``mav`` is the dialect object to parse with (a link's, configured for
    signing; its buffer keeps a frame split across two calls); by default a
    fresh one with robust parsing. What :meth:`decode` dropped is counted:
    ``bad_frames`` bytes that are not a valid frame (bad CRC, garbage
    between frames, a signature ``mav`` rejects), ``unknown_frames`` frames of a
    message id the common dialect does not have (an ArduPilot's
    ``ardupilotmega`` messages). The latter are dropped because nothing in
    the gcs reads them and nothing can check them: pymavlink verifies neither
    their CRC (it needs the message's CRC extra) nor their signature. Their
    bytes, from the last :meth:`decode` only, are in :attr:`unknown` until
    taken (:meth:`take_unknown`), so a log can still hold the whole
    conversation (and a reader that never takes them holds no more than one
    datagram's worth).
    """

    def __init__(self, mav: mavlink2.MAVLink | None = None) -> None:
        if mav is None:
            mav = mavlink2.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
            mav.robust_parsing = True
        self.mav = mav
        self.bad_frames = 0
        self.unknown_frames = 0
        self.unknown: list[bytes] = []

    def take_unknown(self) -> list[bytes]:
        """The raw unknown-id frames the last :meth:`decode` dropped (for a log)."""
        taken, self.unknown = self.unknown, []
        return taken

    def decode(self, data: bytes, *, datagram: bool = False) -> list[Message]:
        """The messages in ``data``: whole frames; a partial one at the end
        waits for more (a stream), or, with ``datagram``, is dropped and
        counted. A datagram holds whole frames, so what it leaves over is
        garbage, and keeping it would swallow the start of the next one."""
        self.unknown = []
        try:
            msgs = self.mav.parse_buffer(bytearray(data)) or []
        except mavlink2.MAVError:
            self.bad_frames += 1
            msgs = []
        if datagram and self.mav.buf_len() > 0:
            self.bad_frames += 1
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        out: list[Message] = []
        for msg in msgs:
            if isinstance(msg, mavlink2.MAVLink_bad_data):
                # A signature refused is counted by the signing dialect.
                if msg.reason != "Invalid signature":
                    self.bad_frames += 1
            elif isinstance(msg, mavlink2.MAVLink_unknown):
                self.unknown_frames += 1
                self.unknown.append(bytes(msg.get_msgbuf()))
            else:
                out.append(msg)
        return out
