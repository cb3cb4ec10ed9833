# The project's firmware, built with Debian's gcc-arm-none-eabi (apt-get install
# gcc-arm-none-eabi libnewlib-arm-none-eabi). The ELFs go to build/, never committed.
CC := arm-none-eabi-gcc
CFLAGS := -mcpu=cortex-m3 -mthumb -Os -g -Wall -Wextra -Werror -ffreestanding -ffunction-sections -Icommon
LDFLAGS := -nostartfiles -Tcommon/lpc1768.ld -Wl,--gc-sections -specs=nano.specs -specs=nosys.specs
BUILD := build

ELFS := $(BUILD)/battery_monitor.elf $(BUILD)/irq_timing.elf $(BUILD)/spin.elf $(BUILD)/fault.elf $(BUILD)/emac_echo.elf

.PHONY: all clean
all: $(ELFS)

$(BUILD)/battery_monitor.elf: battery_monitor/battery_monitor.c common/startup.c common/lpc17xx.h common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ battery_monitor/battery_monitor.c common/startup.c

$(BUILD)/irq_timing.elf: tests/irq_timing.S common/startup.c common/lpc17xx.h common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ tests/irq_timing.S common/startup.c

$(BUILD)/spin.elf: tests/spin.S common/startup.c common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ tests/spin.S common/startup.c

$(BUILD)/fault.elf: tests/fault.S common/startup.c common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ tests/fault.S common/startup.c

$(BUILD)/emac_echo.elf: tests/emac_echo.c common/startup.c common/lpc17xx.h common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ tests/emac_echo.c common/startup.c

clean:
	rm -rf $(BUILD)
